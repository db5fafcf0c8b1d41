# The GPS corpus (hev_rl/sim/real.py: FASTSim's 45 Chicago days of at least 2 km) split by
# vehicle, drawn once with this seed and these shares by hev_rl.sim.real.draw_split before any
# strategy was run on a day, and fixed here (tests/test_real.py checks the draw gives these
# lists). Test days stay test days: a test day run to choose a setting becomes a validation
# day, and is moved here with a note saying so. Per split: days, km, hours driven (key-offs
# shortened to 10 s).
seed: 2026
test_share: 0.3333333333333333
validation_share: 0.16666666666666666
# train: 22 days of 10 vehicles, 2418 km, 44.3 h
train:
  - cmap/4108468_1/2007-06-22
  - cmap/4108468_1/2007-06-23
  - cmap/4108468_1/2007-06-24
  - cmap/4108468_1/2007-06-25
  - cmap/4108468_1/2007-06-26
  - cmap/4108468_2/2007-06-21
  - cmap/4108468_2/2007-06-22
  - cmap/4108468_2/2007-06-27
  - cmap/4109114_1/2007-05-17
  - cmap/4109114_1/2007-05-18
  - cmap/4109114_1/2007-05-19
  - cmap/4109114_1/2007-05-21
  - cmap/4109114_1/2007-05-22
  - cmap/4109114_1/2007-05-23
  - cmap/4112082_1/2007-07-03
  - cmap/4112082_1/2007-07-05
  - cmap/4113492_1/2007-05-17
  - cmap/4115766_1/2007-03-28
  - cmap/4115957_1/2007-04-09
  - cmap/4116813_1/2007-04-05
  - cmap/4116813_2/2007-04-05
  - cmap/4118093_1/2007-08-13
# validation: 8 days of 2 vehicles, 474 km, 10.9 h
validation:
  - cmap/4107032_1/2007-05-21
  - cmap/4107032_1/2007-05-22
  - cmap/4107032_1/2007-05-23
  - cmap/4107032_1/2007-05-24
  - cmap/4107032_1/2007-05-25
  - cmap/4107032_1/2007-05-26
  - cmap/4107032_1/2007-05-27
  - cmap/4115985_1/2007-04-23
# test: 15 days of 9 vehicles, 689 km, 14.6 h
test:
  - cmap/4033363_3/2007-08-20
  - cmap/4033363_3/2007-08-21
  - cmap/4033363_3/2007-08-22
  - cmap/4033363_3/2007-08-23
  - cmap/4105836_2/2007-05-31
  - cmap/4111928_1/2007-05-19
  - cmap/4111928_1/2007-05-21
  - cmap/4111928_1/2007-05-22
  - cmap/4111928_1/2007-05-23
  - cmap/4114555_1/2007-05-31
  - cmap/4115766_2/2007-03-28
  - cmap/4116361_1/2007-03-13
  - cmap/4116721_2/2007-04-09
  - cmap/4116728_1/2007-04-05
  - cmap/4116880_1/2007-04-23
