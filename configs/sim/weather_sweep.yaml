# Weather sweep: ONE unseen procedural route (seed 305; training uses 100.., val 200.., test
# 300..304) driven in all eight weathers with the same seed, so the only difference between the
# sequences is the weather. The study split (configs/sim/default.yaml) has one route per weather,
# which mixes route difficulty into the per-weather table; this set isolates the weather.
# `hybrid simulate --recipe configs/sim/weather_sweep.yaml --out data/sweep --workers 2`
sim: {}
splits:
  test:
    - {trajectory: "procedural:600", weathers: [sunny, overcast, cloudy, snow, rain, night, glare, fog], seed: 305,
       same_seed: true}
