"""aidnav.can: the vehicle CAN bus <-> LCM.

codec.py maps LCM sensor samples to CAN frames and back per the DBC
(aidnav_vehicle.dbc, package data); dumpio.py reads dumps (candump, ASC, BLF,
TRC, CSV) surviving bad records and opens writers and live buses;
can2lcm.py / lcm2can.py are aidnav-can2lcm / aidnav-lcm2can.  May import:
python-can, cantools, lcm, the LCM types, aidnav.cli, aidnav.lcmio,
aidnav.seawater.  (Inside this package `import can` is python-can: imports are
absolute.)
"""
