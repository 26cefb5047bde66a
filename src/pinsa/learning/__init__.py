"""Press-effect dataset, the paper's press analysis and the one-step highest-point predictor.

::

    pinsa collect  -> collect.run_collect   station presses -> dataset.h5 (dataset.py)
    pinsa analyze  -> analysis.run_analyze  Fig. 3: A_press, |dz_avg| vs z_init
    pinsa train    -> train.run_train       predictor.pt + .json + _loss.png (predictor.py)
    nn-greedy      -> predictor.Predictor.load(path).predict_next_highest(state, press_xy_m)

Nothing here imports torch until a predictor is trained or loaded.
"""
