# The quick scoring suite (the tests' and a first look): one 1.5 s move with 2 kg unknown
# and the chapter-5 move, ROS-free. Versioned as standard.yaml is.
name: quick
version: 1
sweeps:
  - moves_quick.yaml
  - chapter5_quick.yaml
