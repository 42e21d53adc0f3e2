format: propeml-mission/1
name: urban_seed1
frame_id: map
carrier_frequency_hz: 2.4e+09
noise_floor_dbm: -94
description: "urban corridors 2.5 m wide, 13 m grid, 6 x 4 junctions, 4 walled-off branches"
scene: urban
seed: 1
generator: "scripts/sim/run.sh --family urban --seed 1 --duration 300 --robots 2 --report-period 2 --threads 1 --out data/missions/urban_seed1"
# rss.csv corrected by a one-off script, since removed (data/missions/README.md; the simulator's
# 10 log10(radios) dB gain error, fixed 2026-12-16): 2890 rows lowered by 4.77-9.54 dB, 264 below -92 dBm dropped;
# its relays were dropped at a best true RSS below -75 - 10 log10(radios) dBm.
