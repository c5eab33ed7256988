"""datas.recorder."""
