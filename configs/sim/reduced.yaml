# Reduced study dataset: 8 train, 2 val, 2 test entries of configs/sim/default.yaml (same
# trajectories, weathers and seeds), ~17 min to simulate on one core. The shipped checkpoint
# (hybrid/assets/MODEL.md) was trained and measured on it.
sim: {}
splits:
  train:
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:0:800", weathers: [sunny], seed: 10}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:800:800", weathers: [overcast], seed: 11}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:2400:800", weathers: [snow], seed: 13}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:3200:800", weathers: [rain], seed: 14}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:4000:800", weathers: [night], seed: 15}
    - {trajectory: "procedural:800", weathers: [cloudy], seed: 101}
    - {trajectory: "procedural:800", weathers: [glare], seed: 105}
    - {trajectory: "procedural:800", weathers: [fog], seed: 106}
  val:
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:0:1000", weathers: [sunny], seed: 40}
    - {trajectory: "procedural:1000", weathers: [rain], seed: 200}
  test:
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:4000:1000", weathers: [rain], seed: 60}
    - {trajectory: "procedural:1000", weathers: [snow], seed: 304}
