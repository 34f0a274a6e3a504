"""SPI link to the driver boards (sections 4.1, 5.2, Figure 14), ROS-free.

``codec`` (versioned frames with sequence number and CRC-32), ``spidev`` (Linux full-duplex
transport), ``emulated`` (a board running two JointFirmware instances behind the same codec),
``link`` (the controller side of one board: numbering, checking answers).
"""
