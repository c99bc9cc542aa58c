# The thesis' white-box root-locus tuning (seed 000 Table 7): balances with a 70 % limit cycle,
# as on the real plant (its loop gain, read in percent, is 8.3x the designed one).
/**:   # any node name: a renamed controller (__node:=...) still matches
  ros__parameters:
    model: utfpr2022
    preset: whitebox_rootlocus
    u_max: 70.0
