"""The iRobot Create 2: Open Interface tables (:mod:`.oi`), the pyserial driver (:mod:`.driver`),
an RPLiDAR A2 source (:mod:`.rplidar`) and a pty emulator for tests (:mod:`.emulator`)."""
