"""The benchmarks: the controller's and the estimator's tick cost, the scenarios'
real-time factors (`dreamer-drake benchmark`) and the LCM link's timing across two
processes (`python -m dreamer_drake.benchmarks.link`)."""
