"""design: linear analysis and controller design -- the report's section 2-5 and chapter 3 as a
toolkit, and the chapter-4/5 feedback-linearization loop seen as a linear system.

``linearization`` (operating points, equilibria, analytic Jacobians of eq. 3-1 and of the
plant's equations), ``finite_differences`` (their check against the plant's own code),
``stability`` (the equilibria classified by their eigenvalues), ``chapter3`` (transfer
functions, section 3-2's PD, root locus, pole map), ``schemes`` (the three schemes' loops,
characteristic loci and the Nyquist count), ``frequency`` (frequency responses, margins),
``voltage_loop`` (the plant closed through a voltage law, continuous or sampled),
``feedback_linearization_loop`` (error dynamics, both controller files, payload mismatch),
``response_check`` (linear step responses next to the emulator's), ``figures`` (the report's
figures, matplotlib Agg), ``summary`` and ``command`` (``mm_arm linear``).

May import: ``mm_msgs_py`` (units, validation), ``mm_sim.model``, ``mm_control.laws``,
``mm_control.runs.closed_loop`` and ``mm_control.runs.scenarios`` (the ROS-free simulation),
numpy, scipy, control (python-control), matplotlib, PyYAML.
Must not import: rclpy or any ROS message package (so not ``mm_msgs_py.parameters``),
``mm_control.nodes``, ``mm_control.bags``, ``mm_control.analysis``, ``mm_control.cli``.
"""
