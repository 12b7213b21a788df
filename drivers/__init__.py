"""Serial drivers for the VN-100 and NMEA GNSS pucks (the only code that imports pyserial)."""
