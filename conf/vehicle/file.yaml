# A FASTSim 2 vehicle file: `vehicle=path/to/vehicle.csv` (or .yaml) selects this with
# vehicle.file set to the file's absolute path (hev_rl/sim/vehicle_file.py). Parameter overrides
# apply on top, as for a DB row: vehicle=my_car.csv vehicle.ess_max_kwh=2
name: null
db_id: null
file: null
