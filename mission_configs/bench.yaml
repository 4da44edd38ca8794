# Benchmark preset: UAV-ON protocol, simulated observer with the realistic VLM error profile (vlm-realistic).
name: bench
method:
  variant: aerobelief
actions:
  max_actions: 150
cameras:
  depth_size: [256, 256]
perception:
  backend: sim
  profile: vlm-realistic
