# The standard suite (standard.yaml, the same parts and seeds) with the amplifiers' back-EMF
# velocity noiseless: what a velocity-sensor-free controller is compared against.
name: standard_no_back_emf_noise
version: 1
sweeps: [moves.yaml, chapter5.yaml, pick_and_place.yaml, mismatch.yaml]
graph: [fault_encoder_dropout.yaml]
plant:
  back_emf_noise_std: 0.0
