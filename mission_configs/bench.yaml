# Benchmark preset: UAV-ON protocol, simulated observer with its fixed default error profile.
name: bench
method:
  variant: aerobelief
actions:
  max_actions: 150
cameras:
  depth_size: [256, 256]
perception:
  backend: sim
  profile: vlm-default
