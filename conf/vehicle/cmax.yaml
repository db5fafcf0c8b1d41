# 2016 Ford C-MAX Energi: power-split plug-in hybrid, 7.6 kWh battery (FASTSim DB row 14).
name: cmax
db_id: 14
