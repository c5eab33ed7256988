"""datas.view."""
