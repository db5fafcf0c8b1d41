# EPA US06 Supplemental FTP, aggressive driving: 600 s, 12.9 km.
name: us06
source: fastsim
file: us06
