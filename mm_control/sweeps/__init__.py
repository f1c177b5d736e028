"""sweeps: many runs of one scenario, ROS-free: sweep files, cases, the engine on a process pool
or Ray, rows, summaries and figures (``mm_arm sweep``; docs/sweeps.md).

    sweep_file   load_sweep: the YAML (grid or samples), validated; iter_cases, stable ids
    axes         what an axis name means and which values it takes
    cases        a case -> its ScenarioSpec (and the row's inputs); check_all
    worker       run_case: build, run (runs.scenario_run.run_spec), analyse -> the row
    rows         the row's columns: inputs, the analysis' metrics, pass/fail per spec
    backends     process pool, Ray, inline
    engine       run_sweep: validate, dispatch, stream rows, summary, figures
    results      results.csv (streamed, resumable) and summary.json
    plots        heat maps and histograms (matplotlib, Agg)
    progress     the progress line
    command      the ``mm_arm sweep`` command line

May import: ``mm_msgs_py``, ``mm_sim.model``, ``mm_control.laws``, the ROS-free modules of
``mm_control.runs`` (``closed_loop``, ``scenarios``, ``scenario_file``, ``scenario_run``),
``mm_control.analysis``, numpy, matplotlib, Ray (optional, only in ``backends``).
Must not import: rclpy or any ROS message package, ``mm_control.nodes``, the graph and
real-time runners, ``mm_control.bags`` beyond what analysis re-exports, ``cli``.
"""
