# The study dataset (DESIGN §7): every weather in every split; real Boreas motion (pieces of
# the two demo drives) plus procedural drives (straights, turns, roundabouts, stops, hills).
# Train uses drive 2021-08-05 and procedural seeds 100..; val and test use disjoint pieces of
# drive 2021-09-02 and procedural seeds 200.. / 300.., every val/test sequence >= 1 km.
# Default sensor sizes (SimConfig defaults): radar 400 x 272 bins at 0.25 m, camera 320x256.
# `hybrid simulate --recipe configs/sim/default.yaml --out data/sim --workers 2`
sim: {}
splits:
  train:
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:0:800", weathers: [sunny], seed: 10}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:800:800", weathers: [overcast], seed: 11}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:1600:800", weathers: [cloudy], seed: 12}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:2400:800", weathers: [snow], seed: 13}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:3200:800", weathers: [rain], seed: 14}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:4000:800", weathers: [night], seed: 15}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:4800:800", weathers: [glare], seed: 16}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:5600:800", weathers: [fog], seed: 17}
    - {trajectory: "boreas-demo:boreas-2021-08-05-13-34:6400:800", weathers: [sunny], seed: 18}
    - {trajectory: "procedural:800", weathers: [overcast], seed: 100}
    - {trajectory: "procedural:800", weathers: [cloudy], seed: 101}
    - {trajectory: "procedural:800", weathers: [snow], seed: 102}
    - {trajectory: "procedural:800", weathers: [rain], seed: 103}
    - {trajectory: "procedural:800", weathers: [night], seed: 104}
    - {trajectory: "procedural:800", weathers: [glare], seed: 105}
    - {trajectory: "procedural:800", weathers: [fog], seed: 106}
  val:
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:0:1000", weathers: [sunny], seed: 40}
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:1000:1000", weathers: [overcast], seed: 41}
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:2000:1000", weathers: [cloudy], seed: 42}
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:3000:1000", weathers: [snow], seed: 43}
    - {trajectory: "procedural:1000", weathers: [rain], seed: 200}
    - {trajectory: "procedural:1000", weathers: [night], seed: 201}
    - {trajectory: "procedural:1000", weathers: [glare], seed: 202}
    - {trajectory: "procedural:1000", weathers: [fog], seed: 203}
  test:
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:4000:1000", weathers: [rain], seed: 60}
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:5300:1000", weathers: [night], seed: 61}
    - {trajectory: "boreas-demo:boreas-2021-09-02-11-42:6600:1000", weathers: [glare], seed: 62}
    - {trajectory: "procedural:1000", weathers: [fog], seed: 300}
    - {trajectory: "procedural:1000", weathers: [sunny], seed: 301}
    - {trajectory: "procedural:1000", weathers: [overcast], seed: 302}
    - {trajectory: "procedural:1000", weathers: [cloudy], seed: 303}
    - {trajectory: "procedural:1000", weathers: [snow], seed: 304}
