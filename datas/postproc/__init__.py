"""datas.postproc."""
