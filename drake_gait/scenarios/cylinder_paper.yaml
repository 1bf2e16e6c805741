# The paper's §6.3 task with the paper's controller: §6.2's values and every extension of it
# off (the "paper" preset, drake_gait.scenario.PRESETS), against the tuned controller of
# cylinder.yaml. The file's own values, and --set, still override the preset's.
preset: paper
object:
  shape: cylinder
  size: [0.03, 0.10]
  mass: 0.5
  friction: 1.0
task:
  lift: 0.011
  yaw_rate: 0.2
  duration: 66.0
controller:
  gaits: true
