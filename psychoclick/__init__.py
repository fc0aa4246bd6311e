"""psychoclick: psychophysics experiments on a simulated ultrasonic haptic button.

The physics follows Gueorguiev-style two-mode plates as controlled in "Control of an
Ultrasonic Haptic Interface for Button Simulation" (EuroHaptics 2020).
"""

__version__ = "0.1.0"
