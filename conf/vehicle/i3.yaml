# 2016 BMW i3 REx: series plug-in hybrid with a 25 kW range extender, 33 kWh battery (DB row 15).
name: i3
db_id: 15
