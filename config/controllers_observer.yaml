# The default controller without a velocity sensor: its feedback-linearization laws and
# least-squares estimator (config/controllers.yaml's sections, the defaults of every
# parameter not given here) fed by a model-based observer per motor, from the encoder counts
# and the motor's own command only; the back-EMF velocity is never read
# (mm_control/laws/observer_control.py; scores in docs/scoreboard.md).
/**:
  ros__parameters:
    law: mm_control.laws.observer_control:ObserverFeedbackLinearization
    law_parameters:
      micro_bandwidth: 200.0
      macro_bandwidth: 200.0
