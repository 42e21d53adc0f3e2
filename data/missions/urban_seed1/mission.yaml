format: propeml-mission/1
name: urban_seed1
frame_id: map
carrier_frequency_hz: 2.4e+09
noise_floor_dbm: -94
description: "urban corridors 2.5 m wide, 13 m grid, 6 x 4 junctions, 4 walled-off branches"
scene: urban
seed: 1
generator: "tools/sim/run.sh --family urban --seed 1 --duration 300 --robots 2 --report-period 2 --threads 1 --out data/missions/urban_seed1"
