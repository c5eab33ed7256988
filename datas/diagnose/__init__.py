"""datas.diagnose."""
