# WLTP class 3 (FASTSim's wltc_3b), its low phase: 589 s, 3.1 km, urban (up to 56.5 km/h): training data
# (a crop of the training cycle), for validation trips such as wltp_c3_low*24 (docs/trips.md).
name: wltp_c3_low
source: fastsim
file: wltc_3b
crop_s: [0, 589]
# How many times the trace is driven in a row (time and distance continuing): a trip.
repeat: 1
