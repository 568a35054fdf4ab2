"""aidnav.serial: serial telegrams of the vessel and the vehicle's sensors -> LCM.

parsers.py turns one received record (NMEA via pynmea2, $PSIMSSB, binary
records) into SI values or a one-line BadRecord; serial2lcm.py is
aidnav-serial2lcm (dumps or live ports); fixcombine.py is aidnav-fixcombine
(vessel DGPS + heading + attitude + HiPAP -> POSITION_FIX).  May import:
pynmea2, pyserial, pymap3d, pyproj, numpy, lcm, the LCM types, aidnav.cli,
aidnav.lcmio, aidnav.seawater.  (`import serial` is pyserial.)
"""
