"""The iRobot Create 2 robot plugin: its serial driver, Open Interface tables, LiDAR and emulator.

:mod:`.oi` holds the Open Interface tables, :mod:`.driver` the pyserial driver, :mod:`.rplidar`
an RPLiDAR A2 source and :mod:`.emulator` a pty emulator for tests."""
