"""Figure scripts (figures/*.png) and the colour-map export."""
