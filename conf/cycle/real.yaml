# Real driving (hev_rl/sim/real.py): cycle=cmap/<vehicle>/<day> (a GPS day from FASTSim's
# Chicago survey sample), cycle=longhaul/<k> (a leg of FASTSim's long-haul cycle, real grade) or
# cycle=tsdc/42648 (FASTSim's graded TSDC trip); `hev-rl cycles` lists them. The rules below
# read a GPS record as a cycle, in this order; each repair is counted (hev-rl cycles).
name: null
source: real
trace: null
# A gap in the record at rest on both sides at least this long is a key-off (parked): 300 s, a
# stop longer than any traffic light's cycle. Of the 945 gaps at rest in FASTSim's days, the
# median is 34 s and 193 are 300 s or more (up to 12 h parked overnight).
key_off_gap_s: 300
# ...and becomes a stop of this long, so that the hours parked do not draw the auxiliaries.
key_off_stop_s: 10
# A gap while moving (GPS dropout) of at most this long is interpolated linearly at 1 Hz; a
# longer one is an error. All 39 in FASTSim's days are 15 s.
max_moving_gap_s: 30
# Beyond these a sample is a spike (it rises beyond one and falls beyond the other), and what
# is left is lowered to them: 5 m/s2 is above any road car's mean launch (0-100 km/h in 5.6 s),
# 10 m/s2 about a full stop on dry asphalt. FASTSim's days reach 4.8 at most.
max_accel_mps2: 5.0
max_decel_mps2: 10.0
# Days (and long-haul legs) shorter than this are left out of the corpus: three of FASTSim's
# 48 GPS days are 0.1-1.0 km.
min_day_km: 2.0
repeat: 1
