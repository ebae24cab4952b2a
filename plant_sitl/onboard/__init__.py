"""What PX4 would run on the vehicle: commander, navigator, position control, land detector, inner loops."""
