"""The benchmarks of `pierlio bench` and `pierlio demo`: estimators on the same bags, drift versus wave-induced
angular rate, GNSS on/off, Table II with SLAM in the loop, speed, and the report rebuilt from results.json."""
