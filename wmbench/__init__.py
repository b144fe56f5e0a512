"""wmbench: does better open-loop prediction mean better closed-loop control?"""

__version__ = "0.1.0"
