"""usblcal: open calibration of USBL acoustic positioning systems.

The package is laid out like the pipeline:

- ``usblcal.frames``    the one frame and rotation convention (conventions.md)
- ``usblcal.read``      survey tables and raw logs in
- ``usblcal.align``     time alignment, projection, line splitting
- ``usblcal.correct``   reference course, heading-deviation and cross-track corrections
- ``usblcal.estimate``  misalignment estimators (the seed's iterative method, least squares)
- ``usblcal.report``    positioning statistics, tables, figures, reports
- ``usblcal.simulate``  surveys with known truth
"""

__version__ = "0.1.0"
