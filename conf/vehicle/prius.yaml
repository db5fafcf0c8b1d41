# 2017 Toyota Prius Prime: series-parallel plug-in hybrid, 8.8 kWh battery (FASTSim DB row 12).
# Any FASTSim vehicle parameter can be overridden: vehicle.ess_max_kwh=12 vehicle.fc_max_kw=60
name: prius
db_id: 12
