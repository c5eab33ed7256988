"""Post-processing: the paper's Section III on any flight file (`datas analyze`)."""

from datas.postproc.analysis import (
    AnalysisConfig,
    FlightAnalysis,
    SegmentAnalysis,
    analyze,
    analyze_flight,
)

__all__ = ["AnalysisConfig", "FlightAnalysis", "SegmentAnalysis", "analyze", "analyze_flight"]
