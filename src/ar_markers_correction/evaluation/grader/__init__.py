"""Grade a student's EKF-SLAM practice against the package's filters (ROS-free).

::

    grade_practice student.py            # a Python file (what ``~filter_file`` takes)
    grade_practice practice.ipynb        # or the practice notebook itself

The student's classes (``ExtendedKalmanFilter``, ``TurtlebotVelocityEkf``,
``VelocityIntegrator``, ``TurtlebotEkfSlam``, with the names and signatures of
``practice/student_template.py``) are run method by method against the reference
implementation, :mod:`ar_markers_correction.filters`, on seeded random inputs:

* the generic filter on a test model of the grader's own (so only the student's
  ``get_x``/``get_P``, ``prediction``, ``update`` and ``compatibilityTest`` are tested);
* every model hook (``calculate_f, _A, _B, _W, _h, _H``, and ``calculate_g, _G_R, _G_y``
  of the SLAM filter), each class's prediction / update, the chi-square gate (a compatible
  innovation accepted, an incompatible one rejected and the state left alone), the state
  augmentation;
* a whole simulated run (world ``cirs_real``, 30 s): the student's classes in
  :class:`~ar_markers_correction.core.pipeline.EkfSlamPipeline`; it passes when its
  absolute trajectory error (ATE, RMS of the position error) is at most
  ``RUN_ATE_FACTOR`` times the reference run's plus ``RUN_ATE_MARGIN`` and its mean pose
  NEES is within a factor ``RUN_NEES_FACTOR`` of the reference run's (a wrong covariance
  can keep the ATE).

Each check says PASS or FAIL; a failure names the first wrong number, where it is (array
index) and the expected value.  Exceptions, ``None`` returns and wrong shapes are failures,
never a crash; each check runs in a worker thread with a time budget, so an endless loop
costs a FAIL, not the session.  The score is passed/total; the exit status is 0 only for
full marks (1 otherwise, 2 when there is no such file).

Which cells of a notebook are the student's classes: the code cells tagged ``practice``
(the practice notebook tags its skeleton cells so); in a notebook without that tag, every
code cell that defines a class, plus the cells that only import.  Cells tagged
``skip-grading`` never run.  IPython magics (``%...``, ``!...``) are skipped.

The modules (of ``ar_markers_correction.evaluation.grader``)
-------------------------------------------------------------
``load``
    The practice's classes and methods; reading the student's ``.py`` file or notebook.
``compare``
    Comparing the student's numbers with the reference's (the failure messages).
``probes``
    The seeded random inputs and the grader's own test model of the generic filter.
``checks``
    Every check, in report order.
``simulated_run``
    What the notebook needs to run the student's classes on the bundled simulated run:
    ``practice_run`` (the simulator's run through the odometry noise and the marker
    corrector, ROS-free) and ``run_filters`` (the pipeline over it).
``report``
    ``grade``, ``grade_file`` and their report.

The command line is :mod:`ar_markers_correction.tools.grade_practice`.
"""
