"""Serial drivers for the VN-100 and NMEA GNSS pucks, and the recorder (``gnss-ins record``).

Only this package imports pyserial. The data flow, one module each:

* :mod:`drivers.serial_link`: a pyserial port read as raw chunks, stamped at receipt;
* :mod:`drivers.framing` and :mod:`drivers.timing`: chunks to lines, lines to host stamps
  (pure, usable on any byte stream);
* :mod:`drivers.vn100` and :mod:`drivers.nmea_gps`: the devices (the VN-100's ``$VNWRG``
  configuration) and their pure line decoders;
* :mod:`drivers.recorder`: both devices into one bag (:class:`gnss_ins.io.writer.BagStreamWriter`);
* :mod:`drivers.emulator` and :mod:`drivers.replay`: sensors on pseudo-terminals, for tests
  and for running the drivers without hardware;
* :mod:`drivers.cli`: the ``record`` and ``replay`` commands.
"""
