# 2016 Hyundai Sonata PHEV: parallel plug-in hybrid, 9.8 kWh battery (FASTSim DB row 16).
name: sonata
db_id: 16
