# 2016 Chevrolet Volt: extended-range plug-in hybrid, 18.4 kWh battery (FASTSim DB row 13).
name: volt
db_id: 13
