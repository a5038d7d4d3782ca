//! Control laws and sensing for seebelow: gravity compensation, probing, impedance control.
