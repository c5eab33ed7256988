"""datas.drivers."""
