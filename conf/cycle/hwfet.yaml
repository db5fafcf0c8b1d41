# EPA Highway Fuel Economy Test: 765 s, 16.5 km.
name: hwfet
source: fastsim
file: hwfet
