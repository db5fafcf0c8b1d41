# WLTP class 3 (FASTSim's wltc_3b), its extra-high phase: 323 s, 8.3 km, motorway (up to 131.3 km/h): training data
# (a crop of the training cycle), for validation trips such as wltp_c3_extra_high*24 (docs/trips.md).
name: wltp_c3_extra_high
source: fastsim
file: wltc_3b
crop_s: [1477, 1800]
# How many times the trace is driven in a row (time and distance continuing): a trip.
repeat: 1
