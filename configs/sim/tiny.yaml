# Tiny dataset recipe for tests and smoke runs: three splits, a few seconds of driving each,
# small sensors. `hybrid simulate --recipe configs/sim/tiny.yaml --out OUT`
sim:
  radar: {range_bins: 128}            # 32 m at 0.25 m bins
  camera: {width: 160, height: 128}
  world: {end_margin_m: 40.0}
splits:
  train:
    - {trajectory: "procedural:40", weathers: [sunny, snow], seed: 1}
  val:
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:300:40", weathers: [night], seed: 3}
  test:
    - {trajectory: "procedural:40", weathers: [fog], seed: 4, strength: 1.5,
       faults: ["camera_blackout:1.0:1.5", "radar_drop:1"]}
