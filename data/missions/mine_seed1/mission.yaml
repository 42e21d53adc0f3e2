format: propeml-mission/1
name: mine_seed1
frame_id: map
carrier_frequency_hz: 2.4e+09
noise_floor_dbm: -94
description: "room-and-pillar limestone mine 159 x 101 m, drifts 15.1 m wide, 5.3 m high, pillars 13.7 m"
scene: mine
seed: 1
generator: "scripts/sim/run.sh --family mine --seed 1 --duration 480 --robots 2 --report-period 2 --threads 1 --out data/missions/mine_seed1"
# rss.csv corrected by a one-off script, since removed (data/missions/README.md; the simulator's
# 10 log10(radios) dB gain error, fixed 2026-12-16): 3046 rows lowered by 4.77-6.99 dB, 181 below -92 dBm dropped;
# its relays were dropped at a best true RSS below -75 - 10 log10(radios) dBm.
