"""The station: the Camera and Robot contracts, the safety envelope, the layout, the factory.

``base`` holds the seams every backend implements (``Camera``, ``Robot``, ``Clock``, ``Station``),
``safety`` the envelope each motion target is checked against, ``layout`` the board, markers and
camera placement, ``aruco`` the printed markers, and ``factory.open_station`` builds the backends a
station file names.
"""
