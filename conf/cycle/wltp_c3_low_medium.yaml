# WLTP class 3 (FASTSim's wltc_3b), its low and medium phases: 1022 s, 7.9 km (up to 76.6 km/h): training data
# (a crop of the training cycle), for validation trips such as wltp_c3_low_medium*24 (docs/trips.md).
name: wltp_c3_low_medium
source: fastsim
file: wltc_3b
crop_s: [0, 1022]
# How many times the trace is driven in a row (time and distance continuing): a trip.
repeat: 1
