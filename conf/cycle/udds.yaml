# EPA Urban Dynamometer Driving Schedule: 1369 s, 12.0 km.
name: udds
source: fastsim
file: udds
