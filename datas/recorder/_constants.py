"""Constants the command line needs without importing the recorder's heavy modules."""

#: ``datas replay --faults`` with no value: an unplug of the serial device, dropped and silent
#: TCP links, corrupt bytes and an unplugged DAQ, at stated fixture times (for gnss-demo: base
#: is serial, rover and loadcell are TCP through the SeriaLan, tower is the DAQ). Timed for
#: speeds up to about 25x: faster, the replay's watchdog floor (half a real second) makes a
#: silent-link outage swallow the later faults of its device.
DEFAULT_FAULTS = (
    "unplug:base@30+3,drop:rover@55,silence:loadcell@60,silence:rover@80,unplug:tower@95+2,"
    "corrupt:rover@110x5,drop:loadcell@120"
)
