"""The station's contracts and layout: what every backend implements and reads.

``base`` holds the seams every backend implements (``Camera``, ``Robot``, ``Clock``, ``Station``),
``safety`` the envelope each motion target is checked against, ``layout`` the board, markers and
camera placement, ``arm`` the A0509-class arm as geometry, ``lens`` pixels to rays through a real
lens, and ``aruco`` the printed markers. The backends themselves, and the factory that opens the
ones a station file names, are ``pinsa.backends`` (hardware) and ``pinsa.sim`` (simulated).
"""
