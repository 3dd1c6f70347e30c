"""armplan: plan, optimize and validate motions for the manipulators of a humanoid robot.

Data flows one way: problem -> robot -> IK -> path -> timing -> control/simulation -> export.
"""

import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())
