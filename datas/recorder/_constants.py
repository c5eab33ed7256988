"""Constants the command line needs without importing the recorder's heavy modules."""

#: ``datas replay --faults`` with no value: an unplug of the serial device, a dropped TCP link,
#: a silent TCP link and corrupt bytes, at stated fixture times (for gnss-demo: base is serial,
#: rover is TCP). Timed for speeds up to about 25x: faster, the replay's watchdog floor (half a
#: real second) makes the silent-link outage swallow the later faults.
DEFAULT_FAULTS = "unplug:base@30+3,drop:rover@55,silence:rover@80,corrupt:rover@110x5"
